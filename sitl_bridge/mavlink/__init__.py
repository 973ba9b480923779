"""What both ends of a MAVLink link share: framing and per-datagram parsing, signing, connection
URLs, tlogs, and one dialect table per autopilot (:mod:`.dialects`)."""
