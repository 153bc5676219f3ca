UPDATE ego_pose SET qw = 0, qx = 0, qy = 0, qz = 0;
