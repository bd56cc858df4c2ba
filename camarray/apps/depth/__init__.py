"""``camarray depth``: the array as a light field with truth — depth maps scored as the HCI benchmark does."""
