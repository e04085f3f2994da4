"""Tests of the CrowdNav demonstration generator (planrl.data.crowdnav / crowdnav_demos / crowdnav_sim)."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest

from planrl.data.crowdnav import (
    PHASES,
    CrowdNavParams,
    generate,
    generation_params,
    load_generated,
    manifest_matches,
    simulate_episode,
    swept_min_distance,
)
from planrl.data.crowdnav_sim import spawn_humans

SMALL = 30  # episodes of the shared small dataset


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    out = tmp_path_factory.mktemp("crowdnav") / "small"
    manifest = generate(out, episodes=SMALL, progress=False)
    return out, manifest


def test_same_seed_gives_identical_files_and_hash(small_dataset: tuple, tmp_path) -> None:
    out, manifest = small_dataset
    again = generate(tmp_path / "again", episodes=SMALL, workers=2, progress=False)
    assert again["content_hash"] == manifest["content_hash"]
    for name in ("manifest.json", "train/ego_fut.npy", "test/nbr_hist.npy", "val/windows.json"):
        assert (out / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
    other = generate(tmp_path / "other", episodes=SMALL, seed=7, progress=False)
    assert other["content_hash"] != manifest["content_hash"]


def test_episode_is_a_function_of_its_rng() -> None:
    a = simulate_episode(np.random.default_rng(2003))
    b = simulate_episode(np.random.default_rng(2003))
    c = simulate_episode(np.random.default_rng(2004))
    assert np.array_equal(a.robot, b.robot) and np.array_equal(a.humans, b.humans)
    assert not np.array_equal(a.humans[0], c.humans[0])


def test_no_human_human_collisions() -> None:
    for i in range(50):
        episode = simulate_episode(np.random.default_rng(2000 + i))
        assert episode.min_human_distance >= 2 * 0.3 - 1e-3, f"episode {i}: {episode.min_human_distance}"


def test_spawn_rule_keeps_starts_and_goals_apart() -> None:
    params = CrowdNavParams()
    min_dist = 2 * params.radius + params.discomfort_dist
    for seed in range(20):
        starts = spawn_humans(np.random.default_rng(seed), params)
        points = np.concatenate([starts, -starts, [params.robot_start, params.robot_goal]])
        for i, start in enumerate(starts):
            others = np.delete(points, [i, i + len(starts)], axis=0)  # a human's own start and goal
            assert np.linalg.norm(others - start, axis=1).min() >= min_dist
            # CrowdNav's noise: within 0.5 * v_pref per axis of the circle.
            assert 4.0 - 0.5 * np.sqrt(2) - 1e-9 <= np.linalg.norm(start) <= 4.0 + 0.5 * np.sqrt(2) + 1e-9


def test_expert_success_rate_in_measured_band() -> None:
    # Measured at dt 0.4 s on 25 disjoint blocks of 200 episodes (seeds 2000..6999): mean 0.906, std 0.023,
    # range 0.87-0.96; seeds 2000..2199 give 0.91. The band is the mean +-0.065.
    outcomes = Counter()
    for i in range(200):
        episode = simulate_episode(np.random.default_rng(2000 + i), CrowdNavParams(dt=0.4))
        outcomes[episode.outcome] += 1
        if episode.outcome == "collision":
            assert episode.min_robot_distance < 0.6
        else:
            assert episode.min_robot_distance >= 0.6
        if episode.outcome == "success":
            assert np.linalg.norm(episode.robot[-1] - np.array([0.0, 4.0])) < 0.3
            assert np.linalg.norm(episode.robot[-2] - np.array([0.0, 4.0])) >= 0.3
    assert sum(outcomes.values()) == 200
    assert 0.84 <= outcomes["success"] / 200 <= 0.97, outcomes
    assert outcomes["collision"] > 0  # the robot is invisible to the humans, so some collisions happen


def test_windows_shapes_frame_and_goals(small_dataset: tuple) -> None:
    out, manifest = small_dataset
    total = 0
    for phase in PHASES:
        w = load_generated(out, phase)
        a = w.arrays
        total += len(w)
        assert len(w) == manifest["splits"][phase]["windows"] > 0
        assert (w.t_obs, w.t_fut, w.n_neighbors, w.dt) == (8, 8, 5, 0.25)
        assert a["nbr_hist"].shape == (len(w), 5, 8, 2) and a["nbr_mask"].shape == (len(w), 5, 16)
        assert a["nbr_mask"][:, :, :8].all()  # absent only past the episode's end (test_crowdnav_clock.py)
        assert np.all(a["ego_hist"][:, -1] == 0)
        np.testing.assert_allclose(a["goal"], a["ego_fut"][:, -1])
        np.testing.assert_allclose(a["nav_goal"] + a["origin"], np.tile([0.0, 4.0], (len(w), 1)), atol=1e-5)
        # The first window of every episode is its start, with the history padded by the start state.
        first = a["frame"] == 0
        np.testing.assert_allclose(a["origin"][first], np.tile([0.0, -4.0], (first.sum(), 1)), atol=1e-6)
        assert np.all(a["ego_hist"][first] == 0)
        # Consecutive windows of an episode agree: origin(t+1) = origin(t) + ego_fut(t)[0].
        same = (a["scene_id"][1:] == a["scene_id"][:-1]) & (a["frame"][1:] == a["frame"][:-1] + 1)
        np.testing.assert_allclose(
            a["origin"][1:][same], (a["origin"][:-1] + a["ego_fut"][:-1, 0])[same], atol=1e-5
        )
        # The future ends inside the episode, padded or not: the last window of each episode ends on the goal.
        last = np.r_[a["scene_id"][1:] != a["scene_id"][:-1], True]
        endpoints = a["origin"][last] + a["goal"][last]
        assert np.all(np.linalg.norm(endpoints - np.array([0.0, 4.0]), axis=1) < 0.3)
    counts = manifest["counts"]
    assert counts["successes"] + counts["collisions"] + counts["timeouts"] == SMALL
    assert sum(s["episodes"] for s in manifest["splits"].values()) == counts["successes"]
    train_ids, test_ids = (load_generated(out, p).arrays["scene_id"] for p in ("train", "test"))
    assert train_ids.max() < test_ids.min()  # split in episode order


def test_window_count_matches_episode_lengths(small_dataset: tuple) -> None:
    out, manifest = small_dataset
    expected = 0
    for i in range(SMALL):
        episode = simulate_episode(np.random.default_rng(2000 + i))
        if episode.outcome == "success":
            expected += episode.n_steps  # padded episode ends: one window per state before the goal
    assert sum(s["windows"] for s in manifest["splits"].values()) == expected


def test_swept_collision_between_steps_is_detected() -> None:
    # Head-on pass: 2 m apart at both step ends, but they meet half-way through the step.
    a0, a1 = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    b0, b1 = np.array([1.0, 0.1]), np.array([-1.0, 0.1])
    assert np.linalg.norm(a0 - b0) > 0.6 and np.linalg.norm(a1 - b1) > 0.6
    assert swept_min_distance(a0, a1, b0, b1) == pytest.approx(0.1)
    # Same motion, no crossing: the closest approach is at an endpoint.
    assert swept_min_distance(a0, a1, a0 + [0, 1.0], a1 + [0, 1.0]) == pytest.approx(1.0)
    assert swept_min_distance([0.0, 0.0], [0.0, 0.0], [3.0, 4.0], [6.0, 8.0]) == pytest.approx(5.0)
    # Broadcast over humans.
    many = swept_min_distance(a0, a1, np.stack([b0, b0 + [0, 2.0]]), np.stack([b1, b1 + [0, 2.0]]))
    np.testing.assert_allclose(many, [0.1, 2.1])


def test_manifest_matching_and_tamper_detection(small_dataset: tuple, tmp_path) -> None:
    out, manifest = small_dataset
    assert manifest_matches(out, {"episodes": SMALL})
    full = {"episodes": SMALL, "seed": 2000, "dt": 0.25, "t_obs": 8, "t_fut": 8, "episode_end": "pad"}
    assert manifest_matches(out, full)
    assert not manifest_matches(out, {"episodes": SMALL + 1})
    assert not manifest_matches(out, {"episodes": SMALL, "dt": 0.4})
    assert not manifest_matches(tmp_path / "missing", {"episodes": SMALL})
    assert json.loads((out / "manifest.json").read_text())["params"] == generation_params(episodes=SMALL)
    with pytest.raises(ValueError, match="unknown CrowdNav generation parameters"):
        generation_params(epsiodes=3)
    with pytest.raises(ValueError, match="phase must be one of"):
        load_generated(out, "training")

    copy = tmp_path / "copy"
    generate(copy, episodes=12, progress=False)
    ego = np.load(copy / "train" / "ego_fut.npy")
    ego[0, 0, 0] += 1.0
    np.save(copy / "train" / "ego_fut.npy", ego)
    with pytest.raises(ValueError, match="content hash differs"):
        load_generated(copy, "train")


def test_gametheoretic_clock() -> None:
    params = CrowdNavParams(dt=0.25)
    assert params.max_steps == 100 and CrowdNavParams(dt=0.4).max_steps == 62
    episode = simulate_episode(np.random.default_rng(2001), params)
    steps = np.linalg.norm(np.diff(episode.robot, axis=0), axis=1)
    # Speed <= v_pref + noise: ORCA caps at 1 m/s, the noise adds at most 0.2 per component.
    assert steps.max() <= (1.0 + 0.2 * np.sqrt(2)) * 0.25 + 1e-6


def test_simulator_uses_the_swept_check() -> None:
    # Seed 2667 at 0.4 s (found by search): the robot and a human are >= 0.6 m apart at both ends of the
    # last step but closer in between; an endpoint-only check would let this episode continue.
    episode = simulate_episode(np.random.default_rng(2667), CrowdNavParams(dt=0.4))
    assert episode.outcome == "collision"
    for state in (-2, -1):
        assert np.linalg.norm(episode.humans[state] - episode.robot[state], axis=1).min() >= 0.6
    assert episode.min_robot_distance < 0.6
