"""The survey of a plant: camera models, flight planning over panel tables, frame footprints and
what the accepted frames cover. Pure geometry: no clock, and no I/O outside `files`.

plant input:   limits (bounds), bounded (JSON/XML decoding), validate (one table's
               geometry), plant (GeoJSON, targets), kml (KML placemarks), geo (ENU frame)
camera:        camera (models, presets, TOML), projection (pose <-> ground homography)
planning:      rows (blocks), layout (lines), passes (cutting, cells), captures (spacing),
               footprints, planner, summary, defaults
accounting:    accounting (coverage, worst GSD, gaps as re-fly passes)
plan file:     plan_doc (document <-> CoveragePlan), files (the only I/O)
launch sites:  launch_sites (LAT,LON, the checks, which drone is at which site)
examples:      synth (synthetic plants)
"""
