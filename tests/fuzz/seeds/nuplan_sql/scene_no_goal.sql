UPDATE scene SET goal_ego_pose_token = NULL;
