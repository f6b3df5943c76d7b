"""Everything MAVLink: frame conversions, encode/decode, endpoints, tlogs. Used by both sides."""
