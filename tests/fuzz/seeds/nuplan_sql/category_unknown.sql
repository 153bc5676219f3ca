UPDATE category SET name = 'unicorn';
