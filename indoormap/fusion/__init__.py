"""The fused pipeline: the foot track matched to the plan, clouds fitted to the model."""
