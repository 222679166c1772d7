"""The bundled example specs (data, shipped in the wheel as natsynth.examples): ``natsynth examples``."""
