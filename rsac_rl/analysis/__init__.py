"""Analysis of finished runs: loading, statistics, grouping by experiment/arm tags, tables, figures, reports
and trajectory inspection."""
