NAME = "samplesize"
PARAMS = ("samplesize", "generate.chunk_size", "generate.max_draws")
DEPS = ("generate", "train")
PACKAGES = ("numpy", "scipy", "python-fcl", "torch")
