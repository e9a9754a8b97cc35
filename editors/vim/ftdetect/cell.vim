" Recognise .cell files (the cellc language of multi-robot production cells).
autocmd BufRead,BufNewFile *.cell setfiletype cell
