"""OpenCL C sources, installed as package data and loaded only through ``normaltools.runtime``."""
