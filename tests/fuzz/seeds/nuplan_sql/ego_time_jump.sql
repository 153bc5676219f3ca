UPDATE ego_pose SET timestamp = timestamp + 1e15 WHERE rowid > 100;
