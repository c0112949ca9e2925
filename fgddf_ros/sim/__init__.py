"""Layer 4, simulation: seeded truth and measurement recordings, the offline team runner
(every rule on the same data) and the Monte Carlo study. Uses the analysis metrics.
"""
