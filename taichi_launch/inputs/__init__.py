"""Loaders for user files (CSV tables, TOML configs, weather files: netCDF and soundings). Host-side only;
no simulation physics here."""
