"""The engine: cached, locked, resumable stage runs (runner), validated params (config), atomic writes, errors,
parallel back ends."""
