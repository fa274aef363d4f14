"""The report: one module per section (`common` holds what sections share), and the robot mesh figure."""
