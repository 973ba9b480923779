"""What a deployed agent imports to act: the policy artifact (:mod:`.artifact`) and the numpy
runtime (:mod:`.numpy_runtime`). Never torch."""
