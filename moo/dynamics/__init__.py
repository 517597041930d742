"""Pure numerics: vehicle assembly, track spectra, batched frequency response, comfort
weightings, springs, metrics and time-domain verification; no files, no optimizer, no CLI."""
