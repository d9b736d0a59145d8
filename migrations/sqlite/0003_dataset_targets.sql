-- Several reflectors per pose (issue 11): a joints file may come with one positions file per
-- target. `datasets.positions_csv` holds target 1's; this table holds the files of targets
-- 2.. as they were sent, so parsing them again gives the same dataset with the same lines.
CREATE TABLE dataset_positions (
    dataset_id INTEGER NOT NULL REFERENCES datasets(id) ON DELETE CASCADE,
    target INTEGER NOT NULL CHECK (target >= 2),
    csv BLOB NOT NULL,
    PRIMARY KEY (dataset_id, target)
);

-- The labels of a dataset's targets, as a JSON array in order (NULL: one target).
ALTER TABLE datasets ADD COLUMN targets TEXT;
