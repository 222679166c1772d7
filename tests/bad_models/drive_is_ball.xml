<mujoco><worldbody><body><joint name='drive' type='ball'/><geom size='0.1'/><site name='s' pos='1 0 0'/></body></worldbody></mujoco>
