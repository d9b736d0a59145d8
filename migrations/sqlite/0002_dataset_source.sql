-- How a dataset's file is read (issue 11): the units it was converted from, the delimiter
-- (NULL: detected from the first non-blank line), the column names of a file without a header
-- (comma-separated, '-' skips a column; NULL: the file has a header), and for a pair of files
-- the positions file (`csv` then holds the joints file). Parsing `csv` this way again gives
-- the dataset, in mm and degrees, with the lines of the file that was sent.
ALTER TABLE datasets ADD COLUMN length_unit TEXT NOT NULL DEFAULT 'mm'
    CHECK (length_unit IN ('mm', 'm', 'in'));
ALTER TABLE datasets ADD COLUMN angle_unit TEXT NOT NULL DEFAULT 'deg'
    CHECK (angle_unit IN ('deg', 'rad'));
ALTER TABLE datasets ADD COLUMN delimiter TEXT
    CHECK (delimiter IN ('comma', 'semicolon', 'tab', 'whitespace'));
ALTER TABLE datasets ADD COLUMN columns TEXT;
ALTER TABLE datasets ADD COLUMN positions_csv BLOB;
