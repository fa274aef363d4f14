NAME = "geometry"
PARAMS = ("robot",)
DEPS = ("generate",)
PACKAGES = ("numpy", "trimesh", "matplotlib")
