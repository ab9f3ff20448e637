# placeholder: the owner of this group replaces it
