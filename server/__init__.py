"""WBC Studio web server (Viser): renders the robot and steers the controller over Zenoh."""
