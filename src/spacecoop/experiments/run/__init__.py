"""One run into a folder: :mod:`.runner` simulates a case and writes its files,
:mod:`.runfolder` makes the folder complete or absent, :mod:`.budget` refuses a run whose
result would not fit on the disk or in memory."""
