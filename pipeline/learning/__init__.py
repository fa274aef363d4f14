"""Learning: the positional encoding, the model families and their search spaces, the hyperparameter search,
PyTorch networks, training, metrics, the paper's own architectures and figures (paper_results), and the rules
that pick a model or an L (selection)."""
