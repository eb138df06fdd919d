"""The indoor model and the records the fused pipeline hands to the exporters."""
