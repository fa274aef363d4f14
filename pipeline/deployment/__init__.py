"""Deployment: ONNX export with a model card, the learned checker, conservative sphere models, and motion
planning with OMPL."""
