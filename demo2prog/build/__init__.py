"""Make-style batch builds: a manifest of demonstrations x cells x targets, a stage graph
per job with content-hash caching, local process pools or Dask for the work (docs/build.md)."""
