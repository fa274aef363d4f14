# SMAC's proposals follow the iteration order of sets of strings, which Python salts per process. The CLI
# runs with this fixed salt (and every worker inherits it), so a trial-budgeted search repeats exactly.
# It is the value Dask's nanny gives its workers by default, so local and Dask runs agree.
HASH_SEED = "6640"
