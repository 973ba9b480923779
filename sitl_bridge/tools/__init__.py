"""Tools behind the CLI: benchmarks (:mod:`.bench`), fuzzing (:mod:`.fuzz`) and the lossy
UDP relay (:mod:`.relay`)."""
