<html><body>not mujoco</body></html>
