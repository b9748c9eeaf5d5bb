"""The rapid-control-prototyping bench: controller and plant as real-time parts over CAN."""
