"""The crew's side, on a laptop on the fleet's network: mission plan files, the operator's link to
the fleet (start, status, abort), the live view in a browser (`ground.web`) and the report's
map. The mission does not need it running."""
