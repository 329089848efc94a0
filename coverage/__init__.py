"""Coverage of a plant: camera models, flight planning over panel tables, frame footprints and
what the accepted frames cover. Pure geometry: no I/O, no clock."""
