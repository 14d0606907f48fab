"""The world the controller lives in: a synthetic walking human and an ankle actuator."""
