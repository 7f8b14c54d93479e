"""Evaluation, metrics and tracking (tracking.py is the only MLflow importer)."""
