"""Studies users run: the Dask sweep runner, the belt-drive resonance study, stability maps, the paper's figures and the validation report."""
