# The viewer's page (plain HTML and JavaScript, no CDN), embedded into the
# binary so `nerfcl view` needs no files at run time.
web_c = custom_target('web_embedded',
  input : ['embed.py', 'viewer.html'],
  output : 'web_embedded.c',
  command : [python, '@INPUT0@', '@OUTPUT@', '@INPUT1@'])
