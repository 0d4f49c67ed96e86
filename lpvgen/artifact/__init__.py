"""The design as a value and a file: the Design class and design.json reading and writing."""
