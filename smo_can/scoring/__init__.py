"""Scoring: run an estimator over a drive and score its trace against the reference."""
