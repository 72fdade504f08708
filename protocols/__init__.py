"""Wire formats and clients: MAVLink missions and files, Zenoh keys and schemas."""
