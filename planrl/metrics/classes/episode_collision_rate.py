"""EpisodeCollisionRate: share of closed-loop episodes that collide with a human."""

from __future__ import annotations

from planrl.metrics.classes._episode_outcome_rate import EpisodeOutcomeRate


class EpisodeCollisionRate(EpisodeOutcomeRate):
    """Share of episodes ending in collision (code 1); ``update(outcome)`` takes (E,) int codes."""

    higher_is_better = False
    outcome_name = "collision"
