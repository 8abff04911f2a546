"""Campaigns at scale (issue 17): a spec of cases (`spec`), each flown headless (`cases`), on
dask.distributed with part files and a merged results.parquet (`runner`). docs/campaigns.md."""
