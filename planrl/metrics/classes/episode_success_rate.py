"""EpisodeSuccessRate: share of closed-loop episodes that reach the goal."""

from __future__ import annotations

from planrl.metrics.classes._episode_outcome_rate import EpisodeOutcomeRate


class EpisodeSuccessRate(EpisodeOutcomeRate):
    """Share of episodes ending in success (code 0); ``update(outcome)`` takes (E,) int codes."""

    higher_is_better = True
    outcome_name = "success"
