"""Links between the companion and the autopilot: MAVLink (pymavlink or MAVSDK)."""
