"""balbot_controller: LQR design (python-control) and the balance controller node."""
