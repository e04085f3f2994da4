"""``make bench``: timings of the planner's hot paths and of one DDPO iteration."""
