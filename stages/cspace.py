NAME = "cspace"
PARAMS = ("cspace",)
DEPS = ("generate", "encode", "search", "train")
PACKAGES = ("numpy", "scikit-learn", "xgboost-cpu", "torch", "python-fcl")
