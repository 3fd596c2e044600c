"""The live receiver and the viewer: what a person watches (above export: wire format, server, page)."""
