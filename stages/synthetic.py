NAME = "synthetic"
PARAMS = ("synthetic", "generate.split")
DEPS: tuple[str, ...] = ()
PACKAGES = ("numpy", "torch")
