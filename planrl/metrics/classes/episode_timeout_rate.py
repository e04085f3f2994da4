"""EpisodeTimeoutRate: share of closed-loop episodes that run out of time."""

from __future__ import annotations

from planrl.metrics.classes._episode_outcome_rate import EpisodeOutcomeRate


class EpisodeTimeoutRate(EpisodeOutcomeRate):
    """Share of episodes ending in timeout (code 2); ``update(outcome)`` takes (E,) int codes."""

    higher_is_better = False
    outcome_name = "timeout"
