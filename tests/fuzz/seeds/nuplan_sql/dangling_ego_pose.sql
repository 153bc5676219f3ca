UPDATE lidar_pc SET ego_pose_token = X'00';
