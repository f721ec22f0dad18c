"""The engine: plain functions over numpy arrays, one module per pipeline stage.

Never imports FreeCAD. See ../shared/DESIGN.md for the flow:
meshprep -> seeds -> sections -> similarity -> outliers -> embedding -> clustering -> sweeps.
"""
