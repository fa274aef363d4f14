"""Hyperparameter search per (model family, L): auto-sklearn 0.15's spaces, SMAC3 / auto-sklearn / paper backends."""
